"""Shipped YAML configurations; this file makes them package data of ``flexcapture_env.configs``."""
