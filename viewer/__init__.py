"""vismap viewer: real-time visibility-map shading with moderngl (window or headless EGL)."""
