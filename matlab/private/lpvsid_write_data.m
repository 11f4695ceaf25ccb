function files = lpvsid_write_data(dir, stem, u, y, mu)
%LPVSID_WRITE_DATA U, Y, MU (samples x channels) as MAT-files in DIR for
%   the binary's --data: one file, or one per experiment when Y is a cell
%   array (U and MU then cell arrays of as many). Empty U or MU are left
%   out. Returns the files' paths and the flags to pass, as one cell row.
if iscell(y)
  count = numel(y);
  if ~isempty(u) && (~iscell(u) || numel(u) ~= count)
    error('lpvsid:data', 'lpvsid: y is a cell array of %d experiments: u must be a cell array of as many (or empty)', count);
  end
  if ~isempty(mu) && (~iscell(mu) || numel(mu) ~= count)
    error('lpvsid:data', 'lpvsid: y is a cell array of %d experiments: mu must be a cell array of as many (or empty)', count);
  end
  files = {};
  for k = 1:count
    uk = []; muk = [];
    if ~isempty(u), uk = u{k}; end
    if ~isempty(mu), muk = mu{k}; end
    files = [files, lpvsid_write_data(dir, sprintf('%s-%d', stem, k), uk, y{k}, muk)]; %#ok<AGROW>
  end
  return
end
if iscell(u) || iscell(mu)
  error('lpvsid:data', 'lpvsid: u or mu is a cell array while y is not (several experiments need cell arrays of each)');
end
s = struct();
s.y = checked(y, 'y', []);
rows = size(s.y, 1);
if ~isempty(u), s.u = checked(u, 'u', rows); end
if ~isempty(mu), s.mu = checked(mu, 'mu', rows); end
file = fullfile(dir, [stem '.mat']);
save('-v7', file, '-struct', 's');
files = {'--data', file};
if isempty(u), files = [files, {'--inputs', ''}]; end
if isempty(mu), files = [files, {'--scheduling', ''}]; end
end

function x = checked(x, name, rows)
if ~isnumeric(x) || ~isreal(x) || ndims(x) ~= 2
  error('lpvsid:data', 'lpvsid: %s must be a real matrix, samples x channels', name);
end
x = double(x);
if isvector(x) && size(x, 1) == 1 && (isempty(rows) || rows ~= 1)
  x = x(:);  % one channel given as a row
end
if ~isempty(rows) && size(x, 1) ~= rows
  error('lpvsid:data', 'lpvsid: %s has %d samples (rows), against %d in y', name, size(x, 1), rows);
end
end
