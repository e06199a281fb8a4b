//! Fast marching geodesics on triangle meshes, geodesic paths and the (μ, ν) coordinate map.
