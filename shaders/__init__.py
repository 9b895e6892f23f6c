"""GLSL sources of the viewer, shipped as package data (loaded by viewer.shaders)."""
