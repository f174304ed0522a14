"""`motskit weights list | get NAME [--file PATH]`: the model zoo (motskit.app.zoo)."""

from __future__ import annotations

import sys


def register(sub) -> None:
    p = sub.add_parser("weights", help="published models: list them, download and convert one",
                       description="The model zoo: published checkpoints motskit can use. `list` shows each "
                                   "(name, kind, format, classes, licence, source); `get NAME` downloads it "
                                   "into the user cache ($XDG_CACHE_HOME/motskit), verifies it where a hash is "
                                   "known, converts it and prints the checkpoint path. A zoo name also works "
                                   "as --segmenter / --embedder.")
    ws = p.add_subparsers(dest="weights_command", metavar="ACTION")
    lp = ws.add_parser("list", help="the zoo: name, kind, format, classes, licence, source",
                       description="Each published model motskit knows: name, kind (segmenter / embedder), "
                                   "format, classes, licence and where it comes from.")
    lp.set_defaults(func=run_list)
    gp = ws.add_parser("get", help="download (or take --file), verify, convert; prints the checkpoint path",
                       description="Download NAME into the user cache with a progress bar (or take a file "
                                   "downloaded by hand with --file, for hosts with a manual step), verify its "
                                   "hash where known, convert it and print the converted checkpoint's path.")
    gp.add_argument("name", help="a name from `motskit weights list`")
    gp.add_argument("--file", default=None, help="the published file, downloaded by hand (hosts with a manual step)")
    gp.add_argument("--force", action="store_true", help="download and convert again")
    gp.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true", help="no progress bar")
    gp.set_defaults(func=run_get)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_list(args) -> int:
    from motskit.app.zoo import cache_dir, converted_path, entries

    for e in entries():
        have = "downloaded" if converted_path(e).is_file() else ("manual download" if e.url is None else "direct download")
        print(f"{e.name}  [{e.role}, {e.format}, {have}]")
        print(f"    classes: {e.classes}")
        print(f"    licence: {e.licence}")
        print(f"    source:  {e.url or e.source}")
        if e.url is None:
            from motskit.app.zoo import POINTTRACK_BAIDU, POINTTRACK_DRIVE

            print(f"    files:   {POINTTRACK_DRIVE} (or {POINTTRACK_BAIDU}); then "
                  f"`motskit weights get {e.name} --file {e.filename}`")
        if e.note:
            print(f"    {e.note}")
    print(f"cache: {cache_dir()}")
    return 0


def run_get(args) -> int:
    from motskit.app.zoo import ZooError, get

    try:
        path = get(args.name, file=args.file, progress=not args.quiet, force=args.force)
    except ZooError as e:
        print(f"motskit weights get: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0
