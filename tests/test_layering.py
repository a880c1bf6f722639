"""vsloco.formulations imports with pinocchio, dartpy and cvxpy blocked (layering rule)."""
import subprocess
import sys
import textwrap


def test_formulations_import_without_upper_layers():
    code = textwrap.dedent("""
        import importlib, pkgutil, sys
        BLOCKED = ("pinocchio", "dartpy", "cvxpy", "clarabel")

        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCKED:
                    raise ImportError(f"blocked: {name}")
                return None

        sys.meta_path.insert(0, Block())
        import vsloco.formulations as pkg
        names = [m.name for m in pkgutil.iter_modules(pkg.__path__)]
        for name in names:
            importlib.import_module(f"vsloco.formulations.{name}")
        from vsloco.formulations import registry
        for module in registry.FORMULATIONS.values():
            module.build(module.Params())
        assert not any(m.split(".")[0] in BLOCKED for m in sys.modules)
        print(len(names))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 6
