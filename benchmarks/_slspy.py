"""Where the SLSpy snapshot is and how the benchmark scripts load it (GPL-3.0: it is run from its own
folder, never copied): `add_slspy_argument` gives a script its --slspy option (default
../shared/peers/SLSpy beside the clone, /work/shared/peers/SLSpy from a git worktree, or $SLSPY), and
`import_slspy` checks the folder, puts it on sys.path and imports the package with its warnings silenced
(it exits with one line when the snapshot is absent)."""

import os
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def default_folder() -> Path:
    beside = ROOT.parent / "shared" / "peers" / "SLSpy"
    return beside if beside.is_dir() else Path("/work/shared/peers/SLSpy")  # a worktree sits one level deeper


def add_slspy_argument(parser) -> None:
    parser.add_argument("--slspy", default=os.environ.get("SLSPY", str(default_folder())),
                        help="folder holding the slspy package (default ../shared/peers/SLSpy or $SLSPY)")


def import_slspy(folder):
    peer_dir = Path(folder)
    if not (peer_dir / "slspy").is_dir():
        sys.exit(f"SLSpy snapshot not found at {peer_dir}; set SLSPY=<folder holding slspy/>")
    sys.path.insert(0, str(peer_dir))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import slspy
    return slspy
