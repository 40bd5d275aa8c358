"""The versions a result was made with, for the metadata of every file jaxtruck writes."""

import importlib.metadata
import subprocess
from pathlib import Path


try:
    VERSION = importlib.metadata.version("jaxtruck")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    VERSION = "0.10.0+local"


def versions() -> dict[str, str]:
    """{package: version} of jaxtruck, JAX and Diffrax."""
    import diffrax
    import jax

    return {"jaxtruck": VERSION, "jax": jax.__version__, "diffrax": diffrax.__version__}


def git_commit() -> str | None:
    """The checkout's commit, when jaxtruck runs from a git checkout (else None)."""
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                           cwd=Path(__file__).parent, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None
