"""``ama cache list|path|clear``: the user cache of learned parts.

The cache (``$AMA_CACHE_DIR``, else the platform's user cache folder, e.g. ``~/.cache/ama-pin``)
holds what was trained for anything other than the shipped configuration: ``ik/`` (IK networks
per arm kinematics), ``compensator/`` (per arm, scenario and controller settings), ``tuned/``
(tuned controller settings per arm, scenario, controller and budget, ``ama tune``), and what
other parts compile there. The shipped weights in the package are never listed or touched.
"""

from __future__ import annotations

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_json_flag, print_json
from ama_pin.core.cache import ArtifactStore


def register(subparsers) -> None:
    """Add ``ama cache list|path|clear [--kind KIND] [--json]``."""
    parser = subparsers.add_parser("cache", help=command_help("cache"),
                                   description=__doc__.split("\n\n")[1])
    sub = parser.add_subparsers(dest="cache_command", metavar="ACTION")
    for name, text in (("list", "the stored artifacts with their keys and sizes"),
                       ("path", "the cache folder"),
                       ("clear", "remove the stored artifacts (all, or one --kind)")):
        p = sub.add_parser(name, help=text, description=text)
        if name != "path":
            p.add_argument("--kind", default=None, help="only this kind (ik, compensator, …)")
        add_json_flag(p)
        p.set_defaults(func=run)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def run(args) -> int:
    """List, show or clear the cache."""
    store = ArtifactStore()
    if args.cache_command == "path":
        out = {"path": str(store.root), "exists": store.root.is_dir()}
        print_json(out) if args.json else print(store.root)
        return 0
    if args.cache_command == "clear":
        removed = store.clear(args.kind)
        if args.json:
            print_json({"path": str(store.root), "removed": [str(p) for p in removed]})
        else:
            print("\n".join(f"removed {p}" for p in removed) or f"nothing to remove in "
                  f"{store.root}")
        return 0
    entries = store.entries(args.kind)
    if args.json:
        print_json({"path": str(store.root),
                    "artifacts": [{"kind": e.kind, "path": str(e.path),
                                   "size_bytes": e.size_bytes, "key": e.key} for e in entries]})
        return 0
    print(f"{store.root}: {len(entries)} artifact(s)")
    for e in entries:
        hashes = ", ".join(f"{k} {v[:12]}" for k, v in (e.key or {}).get("hashes", {}).items())
        print(f"  {e.kind:12s} {e.path.name:44s} {e.size_bytes / 1024:8.0f} KiB  "
              f"{hashes or 'UNREADABLE KEY'}")
    return 0
