//! A black greyscale PNG: the synthetic camera image the run log's annotations are drawn on
//! (an image panel needs an image under its annotations; the plant's camera yields features,
//! not pixels). All zero bytes deflate to a literal and a run of length-258 matches at
//! distance 1 with the fixed Huffman codes: about 2 KB for 640 × 480.

/// Bits into bytes, least significant first (deflate's order).
struct Bits {
    out: Vec<u8>,
    acc: u32,
    n: u32,
}

impl Bits {
    fn put(&mut self, value: u32, count: u32) {
        self.acc |= value << self.n;
        self.n += count;
        while self.n >= 8 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n -= 8;
        }
    }

    /// A Huffman code, most significant bit first.
    fn code(&mut self, code: u32, len: u32) {
        let reversed = code.reverse_bits() >> (32 - len);
        self.put(reversed, len);
    }

    fn finish(mut self) -> Vec<u8> {
        if self.n > 0 {
            self.out.push(self.acc as u8);
        }
        self.out
    }
}

/// A zlib stream of `n` zero bytes (one fixed-Huffman block).
fn zlib_zeros(n: usize) -> Vec<u8> {
    let mut b = Bits {
        out: vec![0x78, 0x01],
        acc: 0,
        n: 0,
    };
    b.put(1, 1); // BFINAL
    b.put(1, 2); // BTYPE = 01, fixed Huffman
    let literal = |b: &mut Bits| b.code(0x30, 8); // literal 0: 0x30 + 0, 8 bits
    let mut left = n;
    if left > 0 {
        literal(&mut b);
        left -= 1;
    }
    while left >= 258 {
        b.code(0xC5, 8); // length code 285 (258): 0xC0 + (285 − 280), 8 bits
        b.code(0, 5); // distance code 0 (1), 5 bits
        left -= 258;
    }
    for _ in 0..left {
        literal(&mut b);
    }
    b.code(0, 7); // end of block (256)
    let mut out = b.finish();
    // Adler-32 of the data: a = 1 (every byte is 0), b = n · 1.
    let (a, s) = (1u32, (n % 65_521) as u32);
    out.extend_from_slice(&((s << 16) | a).to_be_bytes());
    out
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &x in bytes {
        c ^= u32::from(x);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// A black `width` × `height` PNG, 8-bit greyscale.
pub fn black(width: u32, height: u32) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]); // depth 8, greyscale, deflate, no filter set, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    // Each row: filter type 0, then its pixels, all zero.
    let raw = height as usize * (1 + width as usize);
    chunk(&mut out, b"IDAT", &zlib_zeros(raw));
    chunk(&mut out, b"IEND", &[]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crc_is_pngs() {
        // The CRC of "IEND" with no data, as every PNG ends.
        assert_eq!(crc32(b"IEND"), 0xAE42_6082);
    }

    #[test]
    fn small_and_the_right_size() {
        let p = black(640, 480);
        assert!(p.len() < 4096, "{} bytes", p.len());
        assert_eq!(&p[16..24], &[0, 0, 2, 128, 0, 0, 1, 224]);
    }
}
