"""``ama urdf``: write the URDF of an arm description (atomically)."""

from __future__ import annotations

from pathlib import Path

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.core.io import write_text_atomic
from ama_pin.model.description import load_arm_description
from ama_pin.model.urdf_writer import urdf_from_description


def register(subparsers) -> None:
    """Add ``ama urdf [--description FILE] [--output FILE] [--json]``."""
    parser = subparsers.add_parser(
        "urdf", help=command_help("urdf"),
        description="Write the URDF generated from an arm description TOML file. The file is "
        "written atomically: on any error the previous file is left as it was.")
    add_arm_arguments(parser)
    parser.add_argument("--output", metavar="FILE", default=None,
                        help="URDF to write (default: ./ama.urdf for the default description, "
                        "else the description's path with the suffix .urdf)")
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    """Generate and write the URDF; print where it went."""

    desc = load_arm_description(args.description)
    if args.output is not None:
        output = Path(args.output)
    elif args.description is None:
        output = Path("ama.urdf")  # the package's own copy is read-only data
    else:
        output = Path(args.description).with_suffix(".urdf")
    text = urdf_from_description(desc)
    try:
        write_text_atomic(output, text)
    except OSError as exc:
        raise ConfigError("--output", f"cannot write {output} ({exc.strerror or exc})",
                          "argument") from None
    if args.json:
        print_json({"output": str(output), "description": desc.source,
                    "description_sha256": desc.sha256, "bytes": len(text.encode("utf-8")),
                    "joints": desc.n_joints})
    else:
        print(f"wrote {output} ({desc.n_joints} joints, from {desc.source})")
    return 0
