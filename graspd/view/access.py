"""Who may drive the hand through ``graspd view``.

The view connects to the daemon as itself, so the daemon sees every browser's request as the
view's: it runs as an operator (the unit's ``Group=graspd``) and must not lend that right to
anyone who can reach its port. Hence:

* **Token.** At start the view writes a random token to ``view.token_file`` (mode 0640: the
  view's user and the operator group can read it; the unit's runtime directory is 0750). A
  motion request (``execute``, ``open``, ``reset``) must carry it in the ``X-Graspd-Token``
  header; the page asks for it once (or takes it from the URL fragment ``#token=...``, which a
  browser never sends to a server) and keeps it in the tab's session storage.
* **Same origin on every POST.** A POST whose ``Origin`` (or, without it, ``Referer``) is not
  the view's own scheme, host and port is refused, so another site open in the operator's
  browser cannot post to the view; ``Sec-Fetch-Site: cross-site`` is refused too.
* **E-stop always.** ``estop`` and ``stop`` need the same origin but no token: the daemon lets any
  peer stop the hand, and so does the view.
* **Loopback by default.** The view binds 127.0.0.1 unless ``view.host`` says otherwise.
"""

from __future__ import annotations

import hmac
import os
import secrets
from pathlib import Path
from urllib.parse import urlsplit

from graspd.errors import ConfigError

TOKEN_HEADER = "X-Graspd-Token"
TOKEN_MODE = 0o640


def write_token(path: Path) -> str:
    """A fresh random token in ``path`` (0640, replaced atomically); the token."""
    token = secrets.token_urlsafe(24)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, TOKEN_MODE)
        with os.fdopen(fd, "w") as f:
            f.write(token + "\n")
        os.chmod(tmp, TOKEN_MODE)  # the umask may have cleared the group bit
        os.replace(tmp, path)
    except OSError as err:
        raise ConfigError(f"view.token_file: cannot write {path}: {err.strerror or err}") \
            from None
    return token


def token_ok(expected: str, given: str | None) -> bool:
    return given is not None and hmac.compare_digest(expected.encode(), given.strip().encode())


def same_origin(host_header: str | None, scheme: str, origin: str | None, referer: str | None,
                fetch_site: str | None) -> bool:
    """True when the request comes from a page of this very server (scheme, host and port)."""
    if fetch_site is not None and fetch_site not in ("same-origin", "none"):
        return False
    source = origin if origin and origin != "null" else referer
    if not source or not host_header:
        return False
    parts = urlsplit(source)
    return parts.scheme == scheme and parts.netloc.lower() == host_header.lower()
