"""The language: the grammar, the syntax tree with spans, the parser, the printer and the checker.

Text goes in, a checked ``core.Spec`` comes out; nothing here solves or simulates.
"""
