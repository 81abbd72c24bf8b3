"""The asyncio/HTTP shell: uvicorn, FastAPI routes, sockets, the store and the clock."""
