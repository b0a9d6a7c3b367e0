// software-bvh's traversal for one item kind (decals/software_bvh.glsl, lights/software_bvh.glsl
// define BVH(name) and BVH_SET first; both kinds share one shading source, so the
// names are the kind's own and there is no include guard). The tree is the one bvh_build.comp
// makes: level 0 the leaves (one item's padded AABB each, in Morton order; BVH(order)[j] is leaf
// j's packed item), node j of level l + 1 over nodes 2j, 2j + 1 of level l.
//
// An iterator: BVH(begin)() then BVH(next)(p, item) until it returns false gives every item whose
// leaf box holds p (closed boxes), depth first with a private stack. Every node whose box was
// tested counts in BVH(visited). Works at any camera-relative point (reflection hits too).
layout(std430, set = BVH_SET, binding = 0) readonly buffer BVH(Nodes) { float BVH(nodes)[]; };
layout(std430, set = BVH_SET, binding = 1) readonly buffer BVH(Order) { uint BVH(order)[]; };
layout(std430, set = BVH_SET, binding = 2) readonly buffer BVH(Levels) { uvec2 BVH(levels)[]; };  // (first node, count)
layout(std430, set = BVH_SET, binding = 3) buffer BVH(Stats) { uint BVH(stats)[]; };  // x, y: nodes visited (64 bits)

// A stack entry: the level in the top 5 bits, the node's index in its level below (MAX_KEYS
// items need 24 bits). A depth-first walk keeps at most one pending sibling a level.
#ifndef BVH_LEVEL_SHIFT
#define BVH_LEVEL_SHIFT 27u
#define BVH_STACK 33
#endif
uint BVH(stack)[BVH_STACK];
uint BVH(top);
uint BVH(visited);

bool BVH(holds)(uint node, vec3 p) {
    uint o = 6u * node;
    vec3 lo = vec3(BVH(nodes)[o], BVH(nodes)[o + 1u], BVH(nodes)[o + 2u]);
    vec3 hi = vec3(BVH(nodes)[o + 3u], BVH(nodes)[o + 4u], BVH(nodes)[o + 5u]);
    return all(greaterThanEqual(p, lo)) && all(lessThanEqual(p, hi));
}

void BVH(begin)() {
    // The root is the level of one node. Read from the levels, not compiled in: a define of the
    // depth would make a shader variant per item count (none prebuilt, a compile per sweep point).
    uint root = 0u;
    while (BVH(levels)[root].y > 1u) ++root;
    BVH(stack)[0] = root << BVH_LEVEL_SHIFT;
    BVH(top) = 1u;
    BVH(visited) = 0u;
}

bool BVH(next)(vec3 p, out uint item) {
    while (BVH(top) > 0u) {
        uint e = BVH(stack)[--BVH(top)];
        uint level = e >> BVH_LEVEL_SHIFT, j = e & ((1u << BVH_LEVEL_SHIFT) - 1u);
        ++BVH(visited);
        if (!BVH(holds)(BVH(levels)[level].x + j, p)) continue;
        if (level == 0u) {
            item = BVH(order)[j];
            return true;
        }
        uint below = level - 1u, c = 2u * j;
        if (c + 1u < BVH(levels)[below].y) BVH(stack)[BVH(top)++] = (below << BVH_LEVEL_SHIFT) | (c + 1u);
        BVH(stack)[BVH(top)++] = (below << BVH_LEVEL_SHIFT) | c;
    }
    return false;
}

// The point's nodes into the 64-bit total (with the frame's counters only: an atomic a point).
void BVH(end)() {
#if COUNTERS
    uint old = atomicAdd(BVH(stats)[0], BVH(visited));
    if (old + BVH(visited) < old) atomicAdd(BVH(stats)[1], 1u);
#endif
}
