"""What specs mean on concrete traces: the monitor (the reference semantics), simulation of the
dynamics, linearisation of the one-step map, and vacuity of implications."""
