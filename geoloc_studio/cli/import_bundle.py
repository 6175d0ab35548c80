"""`geoloc-studio import-bundle ARCHIVE FOLDER`: verify a bundle member by member, then unpack it
as a new project folder."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("import-bundle", help="verify a bundle (checksums, safe names) and unpack it as a project",
                       description="Refuses tampered members, absolute paths, '..', links and unlisted members; "
                                   "writes nothing until everything is verified. FOLDER must be new or empty.")
    p.add_argument("archive", metavar="ARCHIVE", help="bundle written by `geoloc-studio export --format bundle`")
    p.add_argument("folder", metavar="FOLDER", help="new project folder")
    p.set_defaults(func=run)


def run(args) -> int:
    from geoloc_studio.export import import_bundle

    r = import_bundle(args.archive, args.folder)
    m = r.manifest
    packs = m.get("packs") or []
    qa = m.get("qa")
    print(f"verified {r.files} members ({r.bytes / 1e6:.2f} MB) against {args.archive}'s manifest")
    print(f"project {m.get('project', {}).get('name')} ({m.get('project', {}).get('crs')}), "
          f"{len(packs)} map pack(s): {', '.join(p['segment'] for p in packs) or 'none'}; "
          f"QA verdict: {qa.get('verdict') if qa else 'no QA report in the bundle'}")
    for note in m.get("notes") or []:
        print(f"note: {note}")
    print(f"unpacked into {r.folder}")
    return 0
