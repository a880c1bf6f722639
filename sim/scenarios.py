"""Names of the scenarios and stiffness modes (light: the CLI's --help reads them)."""

SCENARIOS = ("stand", "walk")
MODES = ("high", "low", "variable")
