// Intersection shader of the enumeration hit groups: every AABB the traversal offers is a
// candidate; report it at tmin (inside [tmin, tmax] = [0, 1e-30]) so the any-hit shader runs.
// The exact test lives in any-hit (the intersection step may run more than once per box).
void main() {
    reportIntersectionEXT(gl_RayTminEXT, 0u);
}
