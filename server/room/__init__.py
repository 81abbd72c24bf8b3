"""The pure layer of the service: rooms as state machines, the wire protocol, seat tokens.

Nothing here touches a socket, a clock, a thread or global randomness; the shell in
:mod:`server.shell` pumps bytes, owns time and carries out the effects.
"""
