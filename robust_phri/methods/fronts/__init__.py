"""methods/fronts"""
