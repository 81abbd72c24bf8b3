"""Headless bot headsets that speak FairWalk's WebSocket protocol."""
