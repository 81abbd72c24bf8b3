"""FairWalk's room service: a thin asyncio shell around a pure room state machine."""
