use super::*;

/// `mesh` rendered at 64 px facing the camera (flat normals), as a pixel reader.
fn rendered(mesh: &crate::mesh::Mesh) -> impl Fn(usize, usize) -> [u8; 3] + use<> {
    let mut renderer = Renderer::new(64).unwrap();
    renderer.set_mesh(mesh).unwrap();
    let normals = vec![[0.0, 0.0, 1.0]; mesh.positions.len()];
    let rgb = renderer
        .render(
            &mesh.positions,
            &normals,
            &mesh.colors,
            &Matrix4::identity(),
        )
        .unwrap();
    move |x, y| {
        let i = (y * 64 + x) * 3;
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    }
}

/// A square facing the camera with a red | blue texture renders red on its left half and
/// blue on its right: base-colour textures are sampled per pixel at their UVs.
#[test]
fn a_textured_mesh_shows_its_texture() {
    let texture = image::RgbaImage::from_fn(2, 1, |x, _| {
        image::Rgba(if x == 0 {
            [255, 0, 0, 255]
        } else {
            [0, 0, 255, 255]
        })
    });
    let mesh = crate::mesh::Mesh {
        normals: vec![],
        positions: vec![
            [-0.5, -0.5, 0.0],
            [0.5, -0.5, 0.0],
            [0.5, 0.5, 0.0],
            [-0.5, 0.5, 0.0],
        ],
        colors: vec![[1.0, 1.0, 1.0, 0.0]; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
        uvs: vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
        texture_of: vec![1; 4],
        textures: vec![std::sync::Arc::new(texture.into())],
        alpha_of: vec![],
    };
    let pixel = rendered(&mesh);
    let (left, right) = (pixel(22, 32), pixel(42, 32));
    assert!(left[0] > 3 * left[2].max(10) && left[0] > 100, "{left:?}");
    assert!(
        right[2] > 3 * right[0].max(10) && right[2] > 100,
        "{right:?}"
    );
    // An untextured mesh (layer 0) keeps its vertex colours.
    let plain = crate::mesh::Mesh {
        uvs: vec![],
        texture_of: vec![],
        textures: vec![],
        alpha_of: vec![],
        ..mesh
    };
    let centre = rendered(&plain)(32, 32);
    assert!(
        centre[0] > 150 && centre[0].abs_diff(centre[2]) < 40,
        "{centre:?}"
    );
}

/// Two quads, the near one listed first: blended at half opacity they are sorted far to
/// near, so the near (green) one lies over the far (blue) one; a cut-out quad (mask) shows
/// what is behind it where its texture is transparent.
#[test]
fn blended_surfaces_are_drawn_far_to_near_and_masks_cut_out() {
    use crate::mesh::{Alpha, Mesh};
    let quad = |z: f32, colour: [f32; 4], alpha: Alpha, mesh: &mut Mesh| {
        let base = mesh.positions.len() as u32;
        for (x, y) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
            mesh.positions.push([x, y, z]);
            mesh.colors.push(colour);
            mesh.uvs.push([x + 0.5, 0.5]);
            mesh.texture_of.push(1);
            mesh.alpha_of.push(alpha);
        }
        mesh.indices.extend([0, 1, 2, 0, 2, 3].map(|i| i + base));
    };
    let opaque_white: std::sync::Arc<crate::texture::Texture> =
        std::sync::Arc::new(image::RgbaImage::from_pixel(2, 1, image::Rgba([255; 4])).into());
    let half = Alpha::Blend { opacity: 0.5 };
    let mut blended = Mesh {
        textures: vec![opaque_white.clone()],
        ..Mesh::default()
    };
    quad(0.5, [0.0, 1.0, 0.0, 0.0], half, &mut blended); // near, green, first
    quad(0.0, [0.0, 0.0, 1.0, 0.0], half, &mut blended); // far, blue
    let centre = rendered(&blended)(32, 32);
    assert!(centre[1] > centre[2] + 20, "green over blue: {centre:?}");

    // A mask: the texture's left texel is transparent, so the red quad behind shows there.
    let cut = std::sync::Arc::new(
        image::RgbaImage::from_fn(2, 1, |x, _| {
            image::Rgba(if x == 0 { [255, 255, 255, 0] } else { [255; 4] })
        })
        .into(),
    );
    let mut masked = Mesh {
        textures: vec![cut],
        ..Mesh::default()
    };
    quad(
        0.5,
        [0.0, 0.0, 1.0, 0.0],
        Alpha::Mask {
            cutoff: 0.5,
            opacity: 1.0,
        },
        &mut masked,
    );
    quad(0.0, [1.0, 0.0, 0.0, 0.0], Alpha::Opaque, &mut masked);
    let pixel = rendered(&masked);
    let (left, right) = (pixel(22, 32), pixel(42, 32));
    assert!(
        left[0] > 100 && left[2] < 40,
        "cut out: the red behind, {left:?}"
    );
    assert!(
        right[2] > 100 && right[0] < 40,
        "kept: the blue mask, {right:?}"
    );
}

#[test]
fn a_mip_level_is_the_mean_of_each_two_by_two() {
    let level = image::RgbaImage::from_fn(3, 2, |x, y| {
        image::Rgba([10 * x as u8, 100 * y as u8, 3, 255 - x as u8])
    });
    let half = halved(&level);
    // An odd side's last column is left to the level below it, as a 2 × 2 box drops it.
    assert_eq!(half.dimensions(), (1, 1));
    // (0 + 10 + 0 + 10) / 4, (0 + 0 + 100 + 100) / 4, 3, (255 + 254 + 255 + 254) / 4 rounded.
    assert_eq!(half.get_pixel(0, 0).0, [5, 50, 3, 255]);
    let one = image::RgbaImage::from_pixel(1, 1, image::Rgba([7; 4]));
    assert_eq!(halved(&one).get_pixel(0, 0).0, [7; 4]);
}
