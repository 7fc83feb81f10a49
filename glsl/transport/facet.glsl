// A surface triangle's area seen by the sun (m^2), shared by the geometry
// shaders; needs v_cell, v_height, u_cell_size and u_sun_dir.

vec3 surface_edge(int i) {
    vec2 d = (v_cell[i] - v_cell[0]) * u_cell_size;
    return vec3(d.x, -d.y, v_height[i] - v_height[0]);  // rows run south
}

// Area projected perpendicular to the light; facets facing away get nothing.
float sun_facing_area() {
    vec3 up = cross(surface_edge(1), surface_edge(2));
    up *= sign(up.z);
    return 0.5 * max(-dot(up, u_sun_dir), 0.0);
}
