#include "diffustereo/io/assimp_io.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <utility>
#include <vector>

#include "diffustereo/io/mesh_io_internal.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/file.h"  // fs

namespace diffustereo::mesh_io_internal {

namespace {

cv::Mat DecodeEmbeddedTexture(const aiTexture& tex, const fs::path& path) {
  cv::Mat image;
  if (tex.mHeight == 0) {  // compressed (PNG/JPEG bytes), mWidth = size
    const cv::Mat raw(1, static_cast<int>(tex.mWidth), CV_8U,
                      const_cast<aiTexel*>(tex.pcData));
    image = cv::imdecode(raw, cv::IMREAD_COLOR);
  } else {  // raw BGRA texels
    const cv::Mat bgra(static_cast<int>(tex.mHeight),
                       static_cast<int>(tex.mWidth), CV_8UC4,
                       const_cast<aiTexel*>(tex.pcData));
    cv::cvtColor(bgra, image, cv::COLOR_BGRA2BGR);
  }
  if (image.empty()) Fail("{}: cannot decode embedded texture", path.string());
  return image;
}

}  // namespace

TriangleMesh ReadWithAssimp(const fs::path& path,
                            const MeshReadOptions& options) {
  const std::string name = path.string();
  Assimp::Importer importer;
  // Only triangles: drop point and line primitives.
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE,
                              aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  const aiScene* scene =
      importer.ReadFile(name, aiProcess_Triangulate | aiProcess_SortByPType |
                                  aiProcess_JoinIdenticalVertices |
                                  aiProcess_ValidateDataStructure);
  if (scene == nullptr)
    Fail("{}: cannot read mesh ({})", name, importer.GetErrorString());
  if (scene->mNumMeshes == 0)
    Fail("{}: file contains no triangle meshes", name);

  // Mesh instances with their world transforms.
  std::vector<std::pair<unsigned, aiMatrix4x4>> instances;
  const auto visit = [&](const auto& self, const aiNode* node,
                         const aiMatrix4x4& parent) -> void {
    const aiMatrix4x4 world = parent * node->mTransformation;
    for (unsigned i = 0; i < node->mNumMeshes; ++i)
      instances.emplace_back(node->mMeshes[i], world);
    for (unsigned c = 0; c < node->mNumChildren; ++c)
      self(self, node->mChildren[c], world);
  };
  if (scene->mRootNode != nullptr)
    visit(visit, scene->mRootNode, aiMatrix4x4());
  if (instances.empty())
    for (unsigned m = 0; m < scene->mNumMeshes; ++m)
      instances.emplace_back(m, aiMatrix4x4());

  bool any_colors = false, any_uvs = false, all_normals = true;
  for (const auto& [m, t] : instances) {
    const aiMesh* mesh = scene->mMeshes[m];
    any_colors = any_colors || mesh->HasVertexColors(0);
    any_uvs = any_uvs || mesh->HasTextureCoords(0);
    all_normals = all_normals && mesh->HasNormals();
  }

  std::vector<double> xyz, colors, normals, uvs;
  std::vector<int> faces;
  const aiMaterial* material = nullptr;
  for (const auto& [m, transform] : instances) {
    const aiMesh* mesh = scene->mMeshes[m];
    const int base = static_cast<int>(xyz.size() / 3);
    aiMatrix3x3 normal_matrix(transform);
    const bool mirrored = normal_matrix.Determinant() < 0;
    normal_matrix.Inverse().Transpose();
    for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
      const aiVector3D p = transform * mesh->mVertices[i];
      xyz.insert(xyz.end(), {p.x, p.y, p.z});
      if (any_colors) {
        const aiColor4D c = mesh->HasVertexColors(0) ? mesh->mColors[0][i]
                                                     : aiColor4D(1, 1, 1, 1);
        colors.insert(colors.end(), {std::clamp<double>(c.r, 0, 1),
                                     std::clamp<double>(c.g, 0, 1),
                                     std::clamp<double>(c.b, 0, 1)});
      }
      if (all_normals) {
        const aiVector3D n =
            (normal_matrix * mesh->mNormals[i]).NormalizeSafe();
        normals.insert(normals.end(), {n.x, n.y, n.z});
      }
      if (any_uvs) {
        const aiVector3D t = mesh->HasTextureCoords(0)
                                 ? mesh->mTextureCoords[0][i]
                                 : aiVector3D(0, 0, 0);
        uvs.insert(uvs.end(), {t.x, t.y});
      }
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;
      // A mirroring transform flips the winding; undo it.
      const unsigned b = mirrored ? 2 : 1, c = mirrored ? 1 : 2;
      faces.insert(faces.end(), {base + static_cast<int>(face.mIndices[0]),
                                 base + static_cast<int>(face.mIndices[b]),
                                 base + static_cast<int>(face.mIndices[c])});
    }
    if (material == nullptr && mesh->mMaterialIndex < scene->mNumMaterials)
      material = scene->mMaterials[mesh->mMaterialIndex];
  }
  if (xyz.empty()) Fail("{}: mesh has no vertices", name);

  TriangleMesh mesh;
  mesh.vertices = ToMatrixX3(xyz);
  mesh.faces = ToMatrixX3(faces);
  if (any_colors) mesh.vertex_colors = ToMatrixX3(colors);
  if (all_normals) mesh.vertex_normals = ToMatrixX3(normals);
  if (any_uvs) {
    mesh.uvs = ToMatrixX2(uvs);
    mesh.face_uvs = mesh.faces;
  }
  if (options.load_texture && material != nullptr) {
    aiString texture;
    if (material->GetTexture(aiTextureType_BASE_COLOR, 0, &texture) ==
            AI_SUCCESS ||
        material->GetTexture(aiTextureType_DIFFUSE, 0, &texture) ==
            AI_SUCCESS) {
      if (const aiTexture* embedded =
              scene->GetEmbeddedTexture(texture.C_Str())) {
        mesh.texture = DecodeEmbeddedTexture(*embedded, path);
      } else {
        mesh.texture = LoadTextureOrWarn(
            ReferencedPath(DirOf(path), texture.C_Str()), path);
      }
    }
  }
  mesh.Check(name);
  return mesh;
}

bool AssimpReads(const std::string& extension) {
  Assimp::Importer importer;
  return importer.IsExtensionSupported(extension);
}

}  // namespace diffustereo::mesh_io_internal
