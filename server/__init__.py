"""The FairWalk room service: a pure room layer and the shell around it."""
