// The shadow terminator offset (baker/rays/light_visibility.py has the method and the reasons;
// viewer/numpy_shading.py's `shadow_start` is the twin): on a smooth low-poly mesh the shadow
// lookups start from the fragment moved onto the curved surface its vertex normals describe
// (Hanika, "Hacking the Shadow Terminator"), p' = p - sum_i w_i min(0, (p - P_i).N_i) N_i,
// so the flat neighbours of a triangle no longer shadow a point whose shading normal still
// faces the light.  Pure functions: shaders/shadows.glsl fetches the triangle.

// Barycentric weights of p in the triangle (a, b, c), clamped to it and summing to 1 (a
// fragment centre may lie a little outside its triangle); the centroid for a degenerate one.
vec3 triangle_weights(vec3 p, vec3 a, vec3 b, vec3 c) {
    vec3 e1 = b - a, e2 = c - a, d = p - a;
    float d00 = dot(e1, e1), d01 = dot(e1, e2), d11 = dot(e2, e2);
    float d20 = dot(d, e1), d21 = dot(d, e2);
    float den = d00 * d11 - d01 * d01;
    float s = den > 0.0 ? 1.0 / den : 0.0;
    vec3 w = den > 0.0 ? vec3(0.0, (d11 * d20 - d01 * d21) * s, (d00 * d21 - d01 * d20) * s)
                       : vec3(0.0, 1.0 / 3.0, 1.0 / 3.0);
    w.x = 1.0 - w.y - w.z;
    w = max(w, 0.0);
    return w / max(w.x + w.y + w.z, 1e-30);
}

// q: p moved onto the curved surface of the triangle (P_i, unit normals N_i) at weights w;
// returns whether it is used: the move is not inward, (q - p).g >= 0 with g the face normal on
// the vertex normals' side (else q = p).  The caller also requires a smooth face.
bool terminator_point(vec3 p, vec3 w, vec3 P0, vec3 P1, vec3 P2, vec3 N0, vec3 N1, vec3 N2,
                      out vec3 q) {
    vec3 below = min(vec3(dot(p - P0, N0), dot(p - P1, N1), dot(p - P2, N2)), 0.0);
    vec3 moved = p - (w.x * below.x) * N0 - (w.y * below.y) * N1 - (w.z * below.z) * N2;
    vec3 g = cross(P1 - P0, P2 - P0);
    g = dot(g, N0 + N1 + N2) < 0.0 ? -g : g;
    bool used = dot(moved - p, g) >= 0.0;
    q = used ? moved : p;
    return used;
}
