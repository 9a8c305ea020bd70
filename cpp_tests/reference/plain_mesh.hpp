// Plain arrays shared by the reference libraries and the tests, so that the
// CGAL and OpenMesh code lives in two small translation units that compile once.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

struct PlainMesh {
    std::vector<std::array<double, 3>> vertices;
    std::vector<std::array<std::uint32_t, 3>> triangles;
};

// One undirected edge i < j with its weight ½(cot α + cot β) (one term on a
// boundary edge) and the magnitude ½(|cot α| + |cot β|) that bounds its
// rounding error.
struct EdgeWeight {
    std::uint32_t i, j;
    double weight, magnitude;
};

using Loops = std::vector<std::vector<std::uint32_t>>;
using Vectors = std::vector<std::array<double, 3>>;
