"""The REST edge: FastAPI app, dependencies, problem details and thin routes."""
