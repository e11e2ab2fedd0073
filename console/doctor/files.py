"""The two files a run reads: the config (``config --check``'s checks, the same list ``run`` applies) and the
pose file. Reused, not re-implemented: a doctor that disagrees with ``run`` about a file is worse than none.
"""

from __future__ import annotations

from pathlib import Path

from console import config_checks
from console.arm import poses
from console.config import Config, config_path, load_config
from console.doctor.findings import Finding, failed, info, passed
from console.errors import ConfigError

CONFIG_FIX = ("correct it (`armconsole config --check` lists every problem), or start again from "
              "`armconsole config --print-default`")


def load(path: str | None) -> tuple[Config, Finding]:
    """The config to run the other checks with, and the finding about it: a file that cannot be used gives
    the built-in defaults (so the rest of the report still means something) and a failed finding."""
    check = "config"
    try:
        where: Path | str = config_path(path)
    except RuntimeError as err:  # no home directory
        return Config(), failed(check, f"cannot locate the config file ({err})", "set HOME or pass --config PATH")
    try:
        config = load_config(path, checks=None)
    except ConfigError as err:
        return Config(), failed(check, f"{err} (the checks below use the built-in defaults)", CONFIG_FIX)
    problems = config_checks.problems_of(config_checks.run_checks(config, "run"))
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        return config, failed(check, f"{where}: {problems[0]}{more}", CONFIG_FIX)
    if not config.source:
        return config, info(check, f"{where} not found: the built-in defaults are used",
                            f"`armconsole config --print-default > {where}` writes a commented file to edit")
    return config, passed(check, f"{where} parses and passes every check the console makes")


def pose_finding(config: Config) -> Finding:
    check = "pose file"
    problems = config_checks.pose_file(config)
    if problems:
        return failed(check, problems[0], "correct the file, or move it aside (the console then starts a new one "
                                          "and saves poses there)")
    try:
        path = poses.default_path(config.poses.file or None)
    except RuntimeError:
        path = None
    if path is None or not path.exists():
        return passed(check, f"{path or 'the pose file'} does not exist yet: the first saved pose creates it")
    return passed(check, f"{path} parses")
