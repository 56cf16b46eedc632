"""What the commands' shared flags give: the output folder, the robot, the plant, the gains."""

from __future__ import annotations

from pathlib import Path

from absmc.cli.signals import _stop
from absmc.errors import ConfigurationError

DEFAULT_OUT = Path("absmc-out")


def _default_out(name: str) -> Path:
    """The default output folder ``DEFAULT_OUT/name``, ``name`` made one safe component.

    Raises:
        OutputError: A symlink takes that folder outside ``DEFAULT_OUT``.
    """
    from absmc.errors import OutputError
    from absmc.output import safe_component

    out = DEFAULT_OUT / safe_component(name)
    if not out.resolve().is_relative_to(DEFAULT_OUT.resolve()):
        raise OutputError(f"default output folder {out} is a link to {out.resolve()}, outside "
                          f"{DEFAULT_OUT}/: pass --out to write there")
    return out


def _joints(args) -> str | list[str]:
    """``--joints``: ``"default"``, ``"all"`` or the list of names."""
    if not args.joints:
        return "default"
    return "all" if args.joints == "all" else [j.strip() for j in args.joints.split(",")]


def _load(args):
    from absmc.robot import load_robot

    robot = load_robot(args.robot, joints=_joints(args), mount_fixed=args.mount_fixed)
    _stop.check()  # a Ctrl-C that trimesh's import swallowed
    return robot


def _plant_spec(args):
    """The :class:`absmc.track.MujocoSpec` of ``--plant`` (and its MJCF flags), or ``None``.

    Raises:
        ConfigurationError: ``--plant`` is neither ``mujoco`` nor an ``.xml`` file, or an MJCF
            flag comes without an MJCF.
    """
    from absmc.track import MujocoSpec

    mjcf_flags = [flag for flag, given in (("--joint-map", getattr(args, "joint_map", None)),
                                           ("--replace-actuators",
                                            getattr(args, "replace_actuators", False)))
                  if given]
    if args.plant is None or args.plant == "mujoco":
        if mjcf_flags:
            raise ConfigurationError(f"{' and '.join(mjcf_flags)} apply to an MJCF plant: "
                                     "--plant FILE.xml")
        return None if args.plant is None else MujocoSpec()
    if Path(args.plant).suffix.lower() != ".xml":
        raise ConfigurationError(f"--plant {args.plant!r}: give 'mujoco' (the same URDF in "
                                 "MuJoCo) or an MJCF file (.xml)")
    from absmc.plants.mujoco import parse_joint_map

    joint_map = parse_joint_map(args.joint_map) if args.joint_map else {}
    return MujocoSpec(Path(args.plant), tuple(joint_map.items()),
                      replace_actuators=args.replace_actuators, mount_fixed=args.mount_fixed)


def _file_gains(args, robot, controllers: tuple[str, ...], base=None) -> dict:
    """``--gains-file``'s gains of the controllers that run, by name (``{}`` without it).

    Read for ``robot`` (:func:`absmc.read_gains_file`, missing gains from ``base`` or the
    default rule); a table of a controller that does not run is warned of and not used.

    Raises:
        GainsError: The file cannot be read, or a table, gain or value in it is wrong.
    """
    path = getattr(args, "gains_file", None)
    if path is None:
        return {}
    import warnings

    from absmc.gains_file import read_gains_file

    gains = read_gains_file(path, robot, base=base)
    unused = [name for name in gains if name not in controllers]
    if unused:
        warnings.warn(f"gains file {path}: {', '.join(unused)} not run (--controller), "
                      "its gains not used", UserWarning, stacklevel=2)
    return {name: law for name, law in gains.items() if name in controllers}


def _controller_names(text: str | None, default: tuple[str, ...]) -> tuple[str, ...]:
    """``--controller``'s names: comma-separated, or ``all`` (every registered controller)."""
    if text is None:
        return default
    if text.strip() == "all":
        from absmc.controllers import CONTROLLERS

        return tuple(CONTROLLERS)
    return tuple(c.strip() for c in text.split(","))
