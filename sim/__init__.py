"""vsloco.sim"""
