"""The oscillatory sheet flow of the seed paper (section 4): beds, the sheet-flow parts of a coupled run,
transport and profiles, micromechanics, Voronoi fractions, force networks, figures and the report."""
