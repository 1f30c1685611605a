"""The console: real-time runner, FastAPI service, viser scene, storage and the `centrifuge` CLI."""
