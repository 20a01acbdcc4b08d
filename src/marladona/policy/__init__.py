"""marladona.policy"""
