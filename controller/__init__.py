"""vsloco.controller"""
