"""The bundled synthetic sample session (data files only; see README.md here)."""
