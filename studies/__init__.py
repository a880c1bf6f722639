"""vsloco.studies"""
