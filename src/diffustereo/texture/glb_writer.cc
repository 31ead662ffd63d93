#include "diffustereo/texture/glb_writer.h"

#include <tiny_gltf.h>

#include <cmath>
#include <cstring>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <utility>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {

namespace {

// Appends `bytes` to the buffer (4-byte aligned) as a new buffer view.
int AddView(tinygltf::Model& model, const void* bytes, size_t size,
            int target) {
  std::vector<unsigned char>& data = model.buffers[0].data;
  while (data.size() % 4) data.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = data.size();
  view.byteLength = size;
  view.target = target;
  const auto* p = static_cast<const unsigned char*>(bytes);
  data.insert(data.end(), p, p + size);
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int AddAccessor(tinygltf::Model& model, int view, int component, int type,
                size_t count, std::vector<double> min = {},
                std::vector<double> max = {}) {
  tinygltf::Accessor accessor;
  accessor.bufferView = view;
  accessor.componentType = component;
  accessor.type = type;
  accessor.count = count;
  accessor.minValues = std::move(min);
  accessor.maxValues = std::move(max);
  model.accessors.push_back(accessor);
  return static_cast<int>(model.accessors.size()) - 1;
}

}  // namespace

std::string EncodeGlb(const TriangleMesh& mesh) {
  if (mesh.NumFaces() == 0 || !mesh.HasUvs() || mesh.texture.empty())
    Fail("glb: the mesh needs faces, UVs and a texture");
  TriangleMesh with_normals = mesh;
  with_normals.ComputeVertexNormals();
  // glTF needs unit normals: a vertex that only touches zero-area faces has
  // none, and gets +z.
  for (int v = 0; v < with_normals.vertex_normals.rows(); ++v) {
    auto n = with_normals.vertex_normals.row(v);
    const double len = n.norm();
    if (std::isfinite(len) && len > 1e-12)
      n /= len;
    else
      n << 0, 0, 1;
  }
  // One glTF vertex per distinct (vertex, uv) pair.
  std::map<std::pair<int, int>, uint32_t> index_of;
  std::vector<float> positions, normals, texcoords;
  std::vector<uint32_t> indices;
  indices.reserve(3 * static_cast<size_t>(mesh.NumFaces()));
  std::vector<double> lo(3, 1e300), hi(3, -1e300);
  for (int f = 0; f < mesh.NumFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.faces(f, k), t = mesh.face_uvs(f, k);
      auto [it, added] = index_of.emplace(
          std::make_pair(v, t), static_cast<uint32_t>(index_of.size()));
      if (added) {
        for (int c = 0; c < 3; ++c) {
          const float x = static_cast<float>(mesh.vertices(v, c));
          positions.push_back(x);
          lo[c] = std::min<double>(lo[c], x);
          hi[c] = std::max<double>(hi[c], x);
          normals.push_back(
              static_cast<float>(with_normals.vertex_normals(v, c)));
        }
        texcoords.push_back(static_cast<float>(mesh.uvs(t, 0)));
        texcoords.push_back(static_cast<float>(1.0 - mesh.uvs(t, 1)));
      }
      indices.push_back(it->second);
    }
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", mesh.texture, png))
    Fail("glb: could not encode the texture as PNG");

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "diffustereo";
  model.buffers.resize(1);
  const size_t n = index_of.size();
  const int pos =
      AddAccessor(model,
                  AddView(model, positions.data(), positions.size() * 4,
                          TINYGLTF_TARGET_ARRAY_BUFFER),
                  TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n, lo, hi);
  const int nor =
      AddAccessor(model,
                  AddView(model, normals.data(), normals.size() * 4,
                          TINYGLTF_TARGET_ARRAY_BUFFER),
                  TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
  const int tex =
      AddAccessor(model,
                  AddView(model, texcoords.data(), texcoords.size() * 4,
                          TINYGLTF_TARGET_ARRAY_BUFFER),
                  TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, n);
  const int idx = AddAccessor(model,
                              AddView(model, indices.data(), indices.size() * 4,
                                      TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                              TINYGLTF_TYPE_SCALAR, indices.size());

  tinygltf::Image image;
  image.mimeType = "image/png";
  image.bufferView = AddView(model, png.data(), png.size(), 0);
  model.images.push_back(image);
  tinygltf::Sampler sampler;
  sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
  sampler.minFilter = TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR;
  sampler.wrapS = sampler.wrapT = TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
  model.samplers.push_back(sampler);
  tinygltf::Texture texture;
  texture.source = 0;
  texture.sampler = 0;
  model.textures.push_back(texture);
  tinygltf::Material material;
  material.name = "atlas";
  material.pbrMetallicRoughness.baseColorTexture.index = 0;
  material.pbrMetallicRoughness.metallicFactor = 0;
  material.pbrMetallicRoughness.roughnessFactor = 1;
  material.doubleSided = false;
  model.materials.push_back(material);

  tinygltf::Primitive primitive;
  primitive.attributes["POSITION"] = pos;
  primitive.attributes["NORMAL"] = nor;
  primitive.attributes["TEXCOORD_0"] = tex;
  primitive.indices = idx;
  primitive.material = 0;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh gltf_mesh;
  gltf_mesh.name = "person";
  gltf_mesh.primitives.push_back(primitive);
  model.meshes.push_back(gltf_mesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  std::ostringstream stream;
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, stream, false, true))
    Fail("glb: tinygltf could not write the scene");
  return stream.str();
}

}  // namespace diffustereo
