#include "diffustereo/body/test_body.h"

#include <filesystem>

namespace diffustereo {

const BodyModel& BundledBody() {
  static const BodyModel body = BodyModel::Load(
      std::filesystem::path(DIFFUSTEREO_TEST_DATA_DIR) / "makehuman");
  return body;
}

}  // namespace diffustereo
