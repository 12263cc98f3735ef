"""The Zenoh side of the controller: bus messages, key space, sessions, nodes and security.

The brain, agents and behaviours (``controller``) never import this package, and importing it
loads no Zenoh: ``messages`` and ``topics`` are pure; ``session``, ``remote``, ``controller_node``,
``inbox`` and ``security`` import zenoh themselves.
"""
