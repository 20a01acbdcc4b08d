"""marladona.viz"""
