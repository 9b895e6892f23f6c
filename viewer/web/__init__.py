"""The browser viewer (docs/web.md): `vismap export-web` writes a static site, `vismap view --web`
serves one.

- `export`: the site folder of a bundle and an environment (the arrays the desktop renderer
  uploads, the ES text of the same shaders, a versioned manifest site.json), written whole.
- `serve`: a local HTTP server of a folder on 127.0.0.1 (a free port), in a thread.
- `index.html`, `vismap.js`: the page (raw WebGL2), copied into each site as they are.
"""
