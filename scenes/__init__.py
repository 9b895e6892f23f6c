"""Ready-to-run scenes made by our own generators (meshes and procedural environments)."""
