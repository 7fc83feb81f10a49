"""caustics: seamless, looping caustic textures laid aperiodically (after Stam 1997).

Subpackages in layers that only point down (``tests/test_layers.py`` holds them):

    core < tiling < light < water < model < io < formats < gl < transport < bake
         < mapping < pool < scenes < exports < commands

Data flows up that order: a seed's tiling (``tiling``) and the sea (``water``)
make water tiles; ``transport`` refracts them onto the floor in GL; ``bake``
writes a caustic map per tile variant and frame; ``mapping`` looks a floor's
light up from those maps at render time; ``pool`` lays a pool and lights its
walls; ``scenes`` draws pools and the open sea through a camera; ``exports``
writes folders for other programs.  ``light`` is the numpy optics, ``model`` the
bake's parameters and the CPU references, ``io`` the encoders and atomic writes,
``formats`` every folder kind and manifest, ``gl`` the context and shader
loader.  ARCHITECTURE.md maps them in a page.

Conventions, stated once and used everywhere
--------------------------------------------
* Units: metres for lengths, seconds for time, radians for angles (the wind
  direction, counter-clockwise from east), except the sun's position: elevation
  above the horizon and compass azimuth (0 north, 90 east) in degrees.
* World frame: right-handed, **z up**; x points east, y points north.  The water
  surface at rest is the plane z = 0, the pool floor is the plane z = -depth.
* Tilings are row-major arrays ``tiles[row, col]`` with **row 0 at the top (north)**
  (the convention of ``ammann16.json``).  In a W x H tiling of square tiles of side
  ``L`` the tile at (row, col) covers x in [col*L, (col+1)*L] and
  y in [(H-1-row)*L, (H-row)*L], so the pool's south-west corner is the origin.
* Every 2-D array (vertex grids, maps, images) is indexed ``[row, col]`` with
  **row 0 at the north edge** and col 0 at the west edge.  A vertex grid of n+1
  samples over the rectangle (x0, y0, x1, y1) puts sample (i, j) at
  x = x0 + j*(x1-x0)/n, y = y1 - i*(y1-y0)/n.  Pixel (i, j) of a map with pixel
  size p covering (x0, y0, x1, y1) has its centre at x = x0 + (j+0.5)*p,
  y = y1 - (i+0.5)*p.
* Time: a loop of ``frames`` frames spans ``loop_seconds``; frame f is at time
  f*loop_seconds/frames and frame ``frames`` would equal frame 0.
* Gradients are world gradients (dh/dx east, dh/dy north), dimensionless.
* Light: caustic maps hold floor irradiance in units of the sun's irradiance on a
  plane perpendicular to its rays (a flat, clear water surface under a vertical
  sun gives the Fresnel transmittance, about 0.98).
"""

__version__ = "0.1.0"
