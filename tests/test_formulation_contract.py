"""The formulation contract (`qp_build.CONTRACT`): every registered formulation has it, its
Function's inputs and outputs are the declared names, and `check_instance` refuses bad input."""
import casadi as ca
import numpy as np
import pytest

from vsloco.formulations import qp_build, registry


@pytest.mark.parametrize("name", registry.ORDER)
def test_every_formulation_keeps_the_contract(name):
    module = registry.get(name)
    assert qp_build.contract_gaps(module) == []
    params = module.Params()
    fun = module.build(params)
    assert tuple(fun.name_in()) == module.INPUT_NAMES
    assert tuple(fun.name_out()) == module.OUTPUT_NAMES
    assert fun.name() == module.NAME
    inst = module.random_instance(np.random.default_rng(0), params)
    checked = module.check_instance(params, inst)
    assert set(checked) == set(module.INPUT_NAMES)
    for i, key in enumerate(module.INPUT_NAMES):
        assert checked[key].shape == (fun.size1_in(i), fun.size2_in(i))


@pytest.mark.parametrize("name", registry.ORDER)
def test_check_instance_refuses_a_missing_or_misshapen_input(name):
    module = registry.get(name)
    params = module.Params()
    inst = module.random_instance(np.random.default_rng(1), params)
    first = module.INPUT_NAMES[0]
    with pytest.raises(qp_build.FormulationError, match=first):
        module.check_instance(params, {k: v for k, v in inst.items() if k != first})
    with pytest.raises(qp_build.FormulationError, match=first):
        module.check_instance(params, {**inst, first: np.append(np.ravel(inst[first]), 0.0)})


def test_a_function_is_held_to_its_declared_names():
    x = ca.MX.sym("x")
    assert qp_build.function("f", {"x": x}, {"y": 2 * x}, ("x",), ("y",)).name_out() == ["y"]
    with pytest.raises(qp_build.FormulationError, match="outputs"):
        qp_build.function("f", {"x": x}, {"y": 2 * x, "z": x}, ("x",), ("y",))
    with pytest.raises(qp_build.FormulationError, match="inputs"):
        qp_build.function("f", {"x": x}, {"y": x}, ("u",), ("y",))


def test_a_module_without_part_of_the_contract_is_named():
    import types
    module = types.ModuleType("half")
    module.NAME, module.Params = "half", object
    assert qp_build.contract_gaps(module) == ["declare", "build", "INPUT_NAMES", "OUTPUT_NAMES",
                                              "check_instance", "random_instance"]
