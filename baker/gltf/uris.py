"""The files a glTF's `uri`s name (buffers and images), confined to the asset's folder.

A glTF `uri` is a data: URI or a path relative to the .gltf's folder (glTF 2.0 §3.3.2).  A file
from anyone (a download, a crafted bundle's mesh.glb) could otherwise make vismap read, and
embed in the bundle's mesh.glb, any file the user can read: `/proc/self/environ`, `~/.ssh/…`,
`../../secret` or its %-encoded spelling.  So `uri_file` refuses, in one line:

- a URI with a scheme other than data: (http:, file:, …): vismap reads no URLs;
- an absolute path, and a relative one that leaves the folder once %-decoded and resolved
  (`..`, a symbolic link pointing out): unless `trusted` (`vismap bake --trust-uris`);
- a NUL or an empty path;

and `read_uri` opens only a regular file (a named pipe would block, /dev/zero never ends:
baker.common.safe_files), reading at most the byte length the buffer declares, or MAX_IMAGE_BYTES
for an image.
"""

from __future__ import annotations

import base64
import contextlib
import mimetypes
import os
import re
import urllib.parse
from pathlib import Path

from ..common.errors import UserError
from ..common.safe_files import open_regular, read_at_most

MAX_IMAGE_BYTES = 1 << 29        # 512 MiB: an image file beside the asset, read whole
TRUST_FLAG = "--trust-uris"
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def shown(uri: str) -> str:
    """The URI as one line of an error (escaped, at most 80 characters)."""
    return repr(uri if len(uri) <= 80 else uri[:77] + "...")


def uri_file(source: Path, uri: str, what: str, trusted: bool = False) -> Path:
    """The file that `uri` (of `what`, e.g. "buffer 0") of the glTF `source` names; UserError
    when it is a URL, or leaves the asset's folder and not `trusted` (see the module doc)."""
    where = f"{source}: {what} uri {shown(uri)}"
    if _SCHEME.match(uri):
        raise UserError(f"{where} is a URL; vismap reads only files beside the asset and data: URIs")
    path = urllib.parse.unquote(uri)
    if not path or "\0" in path:
        raise UserError(f"{where} names no file")
    folder = os.path.realpath(Path(source).parent)
    target = os.path.realpath(os.path.join(folder, path))
    if not trusted and (os.path.isabs(path) or os.path.commonpath([folder, target]) != folder):
        raise UserError(f"{where} leaves the asset's folder {folder} (an absolute path, '..' "
                        f"or a link out of it); `vismap bake {TRUST_FLAG}` reads it for an asset you trust")
    return Path(target)


@contextlib.contextmanager
def _opened(source: Path, uri: str, what: str, limit: int | None, trusted: bool):
    """The regular file `uri` names (uri_file), open for reading, no longer than `limit`
    bytes (None: any length); UserError naming the uri for a pipe, a device, a folder, a
    missing or a longer file."""
    file = uri_file(source, uri, what, trusted)
    where = f"{source}: cannot read its {what} {shown(uri)}"
    try:
        with open_regular(file, limit) as fh:
            yield fh, where
    except UserError as exc:
        raise UserError(f"{where} ({str(exc).removeprefix(f'{file}: ')})") from None
    except OSError as exc:
        raise UserError(f"{where} ({exc.strerror or exc})") from None


def read_uri(source: Path, uri: str, what: str, max_bytes: int, trusted: bool = False,
             exact: bool = False) -> bytes:
    """The bytes of the regular file `uri` names (uri_file), at most `max_bytes` of them: the
    first `max_bytes` when `exact` (a buffer of that declared byteLength), else all of a file no
    longer than that (an image).  UserError for a pipe, a device, a folder, a missing file."""
    with _opened(source, uri, what, None if exact else max_bytes, trusted) as (fh, where):
        data = read_at_most(fh, max_bytes)
    if exact:
        return data[:max_bytes]
    if len(data) > max_bytes:
        raise UserError(f"{where} (more than {max_bytes} bytes)")
    return data


def check_image_uri(source: Path, uri: str, trusted: bool = False, what: str = "image") -> None:
    """UserError where `image_data` would refuse a file uri (a URL, out of the folder, not a
    regular file, missing, over MAX_IMAGE_BYTES), found without reading the image: it is
    opened (a pipe or a device never is) and closed."""
    if not uri.startswith("data:"):
        with _opened(source, uri, what, MAX_IMAGE_BYTES, trusted):
            pass


def image_data(source: Path, uri: str, trusted: bool = False, what: str = "image") -> tuple[bytes, str]:
    """(bytes, MIME type) of an image given by a data: URI or a file in the source's folder."""
    if uri.startswith("data:"):
        head, _, payload = uri.partition(",")
        try:
            return base64.b64decode(payload), head[5:].split(";")[0] or "image/png"
        except ValueError:
            raise UserError(f"{source}: an image's data: URI is not base64") from None
    data = read_uri(source, uri, what, MAX_IMAGE_BYTES, trusted)
    mime = mimetypes.guess_type(urllib.parse.unquote(uri))[0]
    if mime is None:
        mime = "image/png" if data[:4] == b"\x89PNG" else "image/jpeg"
    return data, mime
