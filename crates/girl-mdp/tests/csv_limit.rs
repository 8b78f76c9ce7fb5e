//! The CSV reader holds what it reads within a memory limit and says where it was reached.

use girl_mdp::SizeLimit;
use girl_mdp::formats::{FormatErrorKind, read_demonstrations_csv_with_limit};

#[test]
fn rows_past_the_limit_are_an_error_naming_the_line() {
    let mut text = String::from("episode,step,s0,a0,phi0\n");
    for t in 0..100 {
        text.push_str(&format!("0,{t},1,2,3\n"));
    }
    // 3 values of 8 bytes per row, counted twice for the arrays' growth: 48 bytes per row.
    let all =
        read_demonstrations_csv_with_limit(text.as_bytes(), "d.csv", SizeLimit::new(48 * 128));
    assert_eq!(all.unwrap().total_steps(), 100);
    let e = read_demonstrations_csv_with_limit(text.as_bytes(), "d.csv", SizeLimit::new(48 * 40))
        .unwrap_err();
    assert_eq!(e.kind, FormatErrorKind::Dataset);
    // Checked at each power of two of the rows: row 64 (line 65) is the first over 40 rows.
    let m = e.to_string();
    assert!(m.starts_with("d.csv, line 65"), "{m}");
    assert!(m.contains("limit is 1.9 KiB"), "{m}");
}
