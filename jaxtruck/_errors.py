"""The one error of bad input: what the user gave cannot be used.

Every check of an argument, a parameter, a file or a scenario setting raises an `InputError`
(or a subclass: `ParameterError`, `RecordingError`, `ScenarioError`) whose message is one line
that names what is wrong and its unit. The command line turns any of them into that line on
stderr and exit status 2; in Python they are `ValueError`s.
"""


class InputError(ValueError):
    """Input that jaxtruck cannot use; the message names it (and its unit)."""
