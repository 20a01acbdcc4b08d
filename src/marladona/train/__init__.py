"""marladona.train"""
