"""Settings objects built from the keyword shorthands of earlier releases.

The entry points take their settings as small `eqx.Module`s (``stepping=LoadStepping(...)``,
``solver=PseudoArclength(...)``).  The keywords they replaced still work for one release:
`with_shorthand` applies them to the settings object, with a `DeprecationWarning`, and
refuses a keyword that would silently override a settings object also given.
"""

import dataclasses
import warnings


def with_shorthand(settings, shorthand: dict, *, function: str, argument: str, fields: dict, given: bool):
    """`settings` with the fields named by the `shorthand` keywords replaced.

    Arguments:
        settings: the settings object (the default one or the caller's).
        shorthand: the legacy keywords that were passed (name -> value).
        function, argument: the entry point and its settings argument (for the messages).
        fields: legacy keyword -> field name of `settings`.
        given: whether the caller passed `settings` explicitly.

    Raises:
        TypeError: an unknown keyword, or a shorthand together with an explicit `settings`.
    """
    unknown = sorted(set(shorthand) - set(fields))
    if unknown:
        raise TypeError(f"{function}() got unexpected keyword argument(s) {unknown}")
    if not shorthand:
        return settings
    if given:
        raise TypeError(f"{function}(): give {sorted(shorthand)} as fields of {argument}=, not beside it")
    names = ", ".join(f"{fields[k]}={v!r}" for k, v in shorthand.items())
    warn_shorthand(function, shorthand, f"{argument}={type(settings).__name__}({names})", stacklevel=5)
    return dataclasses.replace(settings, **{fields[k]: v for k, v in shorthand.items()})


def warn_shorthand(function: str, shorthand: dict, replacement: str, stacklevel: int = 4) -> None:
    """The `DeprecationWarning` of a legacy keyword shorthand of `function` (`stacklevel`:
    the frames from here to the user's call)."""
    warnings.warn(f"{function}({', '.join(sorted(shorthand))}=...) is shorthand kept for one release; "
                  f"pass {replacement}", DeprecationWarning, stacklevel=stacklevel)
