"""methods/studies"""
