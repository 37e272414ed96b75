"""usvfleet"""
