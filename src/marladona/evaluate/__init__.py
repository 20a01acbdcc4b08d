"""marladona.evaluate"""
