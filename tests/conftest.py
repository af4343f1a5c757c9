import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# the CLI keeps compiled programs on disk (reload.cli); tests that want it say so
os.environ.setdefault("RELOAD_JAX_CACHE", "0")
