// Generated for: value tangle, domain box.
template <unsigned N>
struct Arr {
    float v[N];
    __device__ __forceinline__ float& operator[](unsigned i) {
        return v[i];
    }
    __device__ __forceinline__ const float& operator[](unsigned i) const {
        return v[i];
    }
};

__constant__ float W[12];

__device__ __forceinline__ float w(unsigned i) {
    return W[i];
}

// `Normalisation::to_world`: c + p·r.
__device__ __forceinline__ float3 to_world(float3 p) {
    return vec3(w(0u), w(1u), w(2u)) + p * w(3u);
}

// `Normalisation::value`: 2 (v − vmin)/(vmax − vmin) − 1, or v − vmin for a constant field.
__device__ __forceinline__ float normalise_value(float v) {
    const auto range = w(5u);
    if (range > 0.0f) {
        return 2.0f * (v - w(4u)) / range - 1.0f;
    }
    return v - w(4u);
}

// `Scene::value_at` of an analytic field.
__device__ __forceinline__ float scene_value(float3 p) {
    const auto x = to_world(p);
    const auto q = x * x;
    const auto v = dot3(q, q) - q.x - q.y - q.z;
    return normalise_value(v);
}

// `Scene::sdf_at` of an analytic SDF.
__device__ __forceinline__ float scene_sdf(float3 p) {
    const auto x = to_world(p);
    const auto q0 = abs(x - vec3(w(6u), w(7u), w(8u))) - vec3(w(9u), w(10u), w(11u));
    const auto s0 = length3(max(q0, vec3(0.0f))) + min(max_element3(q0), 0.0f);
    return s0 / w(3u);
}

// `LocalBound::of` without bricks: none.
__device__ __forceinline__ float brick_side() {
    return 0.0f;
}

__device__ __forceinline__ float brick_relative(float3 p) {
    return 0.0f;
}

